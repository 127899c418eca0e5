"""The live Meshcat server's entry script, run as ``python -c <this file> PARENT_PID ROOT``.

It is read as text by :mod:`parallel_dyn.viewer.live` and never imported (it imports
nothing of parallel_dyn, so the server starts fast and alone). On Linux it first asks
the kernel for SIGTERM when its parent dies (``prctl(PR_SET_PDEATHSIG)``), exits if
the parent is already gone, then runs meshcat's own server on ROOT (the folder of
the live page with the legend), which it removes when it stops, also when the parent
died without cleaning up (on SIGTERM: at once, in the signal handler).
"""
import os
import sys

if __name__ == "__main__":
    parent, ROOT = int(sys.argv[1]), sys.argv[2]
    if sys.platform.startswith("linux"):
        import ctypes
        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, 15, 0, 0, 0)  # PR_SET_PDEATHSIG, SIGTERM
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:
        sys.exit(0)
    sys.argv = ["meshcat-server"]
    import shutil
    import signal
    def _stop(signum, frame):
        # remove the page and exit here, not by raising SystemExit: an exception raised
        # inside the server's event loop can be caught there, and the server would live on
        shutil.rmtree(ROOT, ignore_errors=True)
        os._exit(128 + signum)

    signal.signal(signal.SIGTERM, _stop)
    from meshcat.servers import zmqserver
    zmqserver.VIEWER_ROOT = ROOT  # the page with the legend (templates/live.html)
    try:
        zmqserver.main()
    finally:
        shutil.rmtree(ROOT, ignore_errors=True)
