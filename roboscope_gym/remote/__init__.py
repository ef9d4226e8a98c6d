"""The off-site mode: `roboscope serve`, a training console in the browser over the same command path
as the on-site window (`serve`: the process; `app`: the web application; `hub`: roles, lock and
emergency stop; `device`: the browser's keyboard; `frames`: the pictures; `protocol`: the messages)."""
