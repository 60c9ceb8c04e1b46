"""Built-in machine profiles (YAML), installed as package data of ``carlatune.profiles``."""
