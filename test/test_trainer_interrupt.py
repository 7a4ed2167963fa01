"""Ctrl-C during overlapped PPO: the main thread waits for the background rollout, and a SIGINT
the kernel delivers to another thread must still end the wait: a plain ``Thread.join()`` runs no
bytecode, so the handler never ran and the trainer hung (seen on a live run)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import os, signal, threading
    from gp3_ros.training.runner import _Background

    release = threading.Event()

    def rollout(stop):  # a rollout stuck on a worker that never answers
        release.wait()  # never set: only the interrupt can end the wait
        return {}

    # a shell's background job starts with SIGINT ignored, and Python then keeps it ignored
    signal.signal(signal.SIGINT, signal.default_int_handler)
    # the kernel hands the signal to a thread that does not block it, not to the main
    # thread; Python runs its handler in the main thread at that thread's next bytecode
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    bg = _Background(rollout)
    threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT)).start()
    try:
        bg.result()
        print("finished")
    except KeyboardInterrupt:
        print("interrupted")
""")


def test_a_sigint_taken_by_another_thread_ends_the_wait_for_the_background_rollout():
    out = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                         timeout=60)  # the old join hung here
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "interrupted"
