"""The one boundary for bad input: every error a user can cause (a file, a parameter, a message, a model,
a bag) derives from ``InputError``. The CLI and the node runtime print it as one line that names the input,
with exit status 2; anything else that escapes is a bug and keeps its traceback.

It lives in ``sim_node`` because the simulator and the node runtime need it and must not import chute_mapper.
"""


class InputError(ValueError):
    """Bad input; the message names the file, field or value and says what is wrong."""
