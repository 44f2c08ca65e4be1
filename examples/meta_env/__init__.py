"""An example task distribution plugged into hyperjax from outside its `envs/` package (see README.md)."""
