"""The application: settings, the planner, and the runs that tie the layers together.

``solve`` (a pair or one photo, with ROIs or automatic regions), the sun's
inference, the real-sky model around a run, ``sky``, ``lab``, ``batch`` and
the time series.  Functions here raise :class:`~sunshade.errors.SunshadeError`
subclasses; the command line maps them to exit codes.
"""
