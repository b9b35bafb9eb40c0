"""The parts of the fault table, ``python benchmarks/faults.py [--only PART]`` (its module doc
says what each row measures): ``sim`` and ``hil`` (sim.py), ``supervisor``, ``guards``,
``mavlink``, ``tendons`` and ``buckling`` (devices.py); ``secure`` is benchmarks/secure_faults.py.
The stacks and the observer that times them are tests/safety/faultstack.py."""
