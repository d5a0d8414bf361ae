"""The shipped scene configs (TOML; see ``newton_branch.apps.scenes``), installed as ``newton_branch.scenes``."""
