"""``python -m spvtp_bench ...`` is ``spvtp-bench ...`` (the interpreter's own install, whatever is on PATH)."""

from spvtp_bench.cli import main

if __name__ == "__main__":
    main(prog_name="spvtp-bench")
