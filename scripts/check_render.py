"""Exit 0 when SAPIEN can create a Vulkan render device, 1 otherwise (prints the reason)."""
import sys
import warnings


def main(argv=None) -> int:
    # a probe run before the project is installed: it imports nothing of it, not even the CLI helper
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help", "help") for a in argv):
        print(__doc__)
        return 0
    if argv:
        print(f"scripts/check_render.py: takes no arguments, got {argv[0]!r}", file=sys.stderr)
        return 2
    warnings.filterwarnings("ignore")
    try:
        import sapien

        sapien.render.RenderSystem()
    except Exception as exc:  # SAPIEN raises RuntimeError subclasses with driver messages
        print(f"render check: {exc}".splitlines()[0])
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
