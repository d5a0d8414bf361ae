"""The compiled solver: ``br.compile``, ``Solver`` and its drivers (one per worker kind), binding of the
problem's arrays to the device, module loading and timing, and the row tables of reads and writes."""
