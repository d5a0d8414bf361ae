"""The shipped scene configs (TOML; see ``newton_branch.apps.scene_files``), installed as ``newton_branch.scenes``."""
