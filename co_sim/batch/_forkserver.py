"""Imported by the forkserver of a sweep (``set_forkserver_preload``): the forkserver is killed
when the process that started it dies (a sweep killed with SIGKILL), and with it, through
their own PR_SET_PDEATHSIG (``worker.init_worker``), the workers it forked."""

import os

if os.environ.get("CO_SIM_SWEEP_MAIN") == str(os.getppid()):
    from .worker import die_with_parent

    die_with_parent()
