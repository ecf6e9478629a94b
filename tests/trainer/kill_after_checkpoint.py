"""auxdistill-train that SIGKILLs itself right after its k-th write of checkpoints/last.pt: a crash
at a known point of training, however fast the machine.

    python -m tests.trainer.kill_after_checkpoint K [training overrides ...]
"""
import os
import signal
import sys


def main() -> None:
    k = int(sys.argv[1])
    sys.argv = [sys.argv[0], *sys.argv[2:]]
    replace, written = os.replace, 0

    def replace_then_die_at_k(src, dst, *args, **kwargs):
        # checkpoints are written to a temporary file and moved into place: the move is the write
        nonlocal written
        replace(src, dst, *args, **kwargs)
        dst = os.fspath(dst)
        if os.path.basename(dst) == "last.pt" and os.path.basename(os.path.dirname(dst)) == "checkpoints":
            written += 1
            if written == k:
                os.kill(os.getpid(), signal.SIGKILL)

    os.replace = replace_then_die_at_k
    from auxdistill.train import main as train

    train()


if __name__ == "__main__":
    main()
