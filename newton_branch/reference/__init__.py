"""Float64 references every generated schedule is tested against, sharing no code with the generator.

* ``oracle``: the dense lifted system of a problem formed without any plan, solved by numpy;
* ``executor``: the front program of a plan executed in float64 (eqs. 3-6).
"""
