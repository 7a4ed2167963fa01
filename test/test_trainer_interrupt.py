"""Ctrl-C during overlapped PPO: the main thread waits for the background rollout, and a SIGINT
the kernel delivers to another thread must still end the wait: a plain ``Thread.join()`` runs no
bytecode, so the handler never ran and the trainer hung (seen on a live run)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent("""
    import signal, threading, time
    from gp3_ros.training.runner import _Background

    release = threading.Event()

    def rollout(stop):  # a rollout stuck on a worker that never answers
        release.wait()  # never set: only the interrupt can end the wait
        return {}

    def ctrl_c_on_another_thread():  # the kernel handed the SIGINT to this thread
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        time.sleep(0.5)
        signal.pthread_kill(threading.get_ident(), signal.SIGINT)

    # Python's handler (a shell's background job starts with SIGINT ignored, and a parent may
    # hand down a blocked mask); the main thread blocks SIGINT, so only the other thread takes
    # it and Python runs the handler in the main thread at that thread's next bytecode
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    bg = _Background(rollout)
    threading.Thread(target=ctrl_c_on_another_thread, daemon=True).start()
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
