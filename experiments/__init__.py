"""The named experiments (YAML), shipped inside the package as `legged_fault.experiments`."""
