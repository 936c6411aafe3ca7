"""What a person looks at: the meshcat views and the report page."""
