"""The robot models, shipped inside the package as `legged_fault.resources`."""
