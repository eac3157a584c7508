"""Robot configuration files (YAML), installed as the data package ``ecflow_opt.robots``."""
