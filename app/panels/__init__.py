"""GUI panels, one module each, each a `populate_<panel>(...)` function."""
