"""Choosing a configuration: what ``order="auto"`` / ``schedule="auto"`` and ``newton-branch tune`` decide.

* ``configs``: the one spelling of a configuration, ``ORDER/SCHEDULE[+specialize][@BLOCK_DIM]`` (plan or
  time axis, schedule, plan-specialised, block size), ``AUTO``, ``ORDERS``, ``TIMES``, the candidates;
* ``costmodel``: the fitted cost model shipped as ``cost_model.json`` (``bench/fit_cost_model.py``);
* ``cache``: the tuning cache file ``newton-branch tune`` writes and ``"auto"`` reads;
* ``compile_bound``: what is left out for compiling too long (``slow_to_compile``), the quick configuration;
* ``choose``: ``Asked`` (what a caller fixed), ``Request`` (one cell) and ``choose``: cache, else cost model,
  else rule, within what the caller fixed;
* ``ik``, ``contact``, ``trajectory``: one policy per application (what may be asked, the candidates, the
  default rule), each with ``choose_configuration(problem, batch, device, asked) -> (Configuration, info)``.

The adapters call their application's policy; nothing here imports ``adapters/`` or ``apps/``.
"""
