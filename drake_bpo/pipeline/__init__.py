"""The solver's stages: reach, IK (closed-form and Drake's), motion, timing, and the solver that chains them; the validator."""
