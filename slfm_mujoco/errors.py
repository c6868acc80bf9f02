"""User-facing errors: one line, naming the parameter and the allowed range."""


class SlfmError(ValueError):
    """A user mistake (bad parameter, missing file); the CLI prints it and exits 2."""


class ParameterError(SlfmError):
    """A parameter outside its allowed range."""


class Divergence(SlfmError):
    """A signal of a running computation became non-finite (NaN or inf).

    Not bad input: inside :func:`slfm_mujoco.sim.closed_loop.run_loop` it ends the run with
    status ``diverged``, a result written like any other; elsewhere it is one line.
    """
