"""Applications over the library and its Newton adapters: the ``newton-branch`` command line, scene
configs and their runner, robot loading (``robots``), the contact worlds (``worlds``), the paper's IK problems for plan
reports, and the one benchmark timing protocol."""
