"""The task and robot model: CoBRA tasks and solutions, their JSON, the robot assembly, generated tasks."""
