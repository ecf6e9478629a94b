"""Exit 0 when SAPIEN can create a Vulkan render device, 1 otherwise (prints the reason)."""
import sys
import warnings


def main() -> int:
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
