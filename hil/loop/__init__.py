"""The loop: bench files, controllers, safety, experiments, the box opener and the executive."""
