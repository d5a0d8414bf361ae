"""The old path of the contact worlds, which live in ``newton_branch.apps.worlds`` (docs/decisions.md)."""

from newton_branch.apps.worlds import DRIVE_KD, DRIVE_KE, ContactWorlds, standing_worlds  # noqa: F401
