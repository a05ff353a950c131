"""The `propdyn` command: one Typer app, one module per command.

Exit codes: 0 success, 1 failed run or mismatch, 2 bad input or usage.

Start-up: a command's module (and whatever it imports: pydantic's schema, h5py, numba,
matplotlib) is imported only when that command runs or its own --help is asked for;
`propdyn --help` lists the commands from the table below without importing any of them.
"""

from __future__ import annotations

import gc
import importlib

import typer
from typer.core import TyperCommand, TyperGroup

from propdyn import __version__

# name, module (defines `register(app)`), the first paragraph of the command's docstring
# (shown by `propdyn --help`; tests/cli/test_startup.py checks it against the command's own).
COMMANDS = (
    ("list", "catalog", "List the built-in scenarios with their descriptions."),
    ("show", "catalog", "Print a built-in scenario's TOML (a starting point for your own)."),
    ("validate", "validate",
     "Validate scenario files: exit 0 if all are valid, 2 otherwise (every problem listed)."),
    ("schema", "schema_cmd", "Print the JSON Schema (draft 2020-12) of the scenario format."),
    ("run", "run", "Simulate SCENARIO and write its result file."),
    ("report", "report",
     "Write one PNG per figure and report.pdf (failed runs too: their data up to the end)."),
    ("compare", "compare", "Compare two result files dataset by dataset (B is the reference)."),
    ("batch", "batch", "Run every scenario x sweep point x Monte Carlo run into DIR."),
    ("warmup", "warmup",
     "Compile every numerical kernel into the cache now (CI images, cluster nodes)."),
)
# Commands that may compile numba kernels in this process: a notice on a terminal meanwhile.
COMPILING_COMMANDS = {"run"}


def _plain_text_parameters() -> None:
    """typer coerces every parameter value through a pydantic TypeAdapter, and importing
    pydantic for it costs more than the rest of `propdyn list` (callgrind: 330 of 730 M
    instructions). A str or bool comes off the command line as it is: those get typer's own
    pass-through coercion. Other types, and a typer without these internals, are unchanged."""
    from typer import _coercion, core

    original = getattr(core, "build_runtime_param", None)
    plain = getattr(_coercion, "PassThroughRuntimeParam", None)
    if original is None or plain is None or getattr(original, "plain_text", False):
        return

    def build_runtime_param(descriptor):
        if descriptor.annotation in (str, bool) and descriptor.file_annotation is None:
            return plain(annotation=descriptor.annotation,
                         parameter_info=descriptor.parameter_info)
        return original(descriptor)

    build_runtime_param.plain_text = True
    core.build_runtime_param = build_runtime_param


_plain_text_parameters()


class _NotLoaded(TyperCommand):
    """A command listed in `propdyn --help` whose module is not imported yet."""

    def __init__(self, name: str, module: str, help_text: str):
        super().__init__(name=name, help=help_text, callback=None)
        self.module = module


def load_command(name: str) -> TyperCommand:
    """Import the command's module and build its click command (what `register` declares)."""
    for listed, module, _ in COMMANDS:
        if listed == name:
            sub = typer.Typer(add_completion=False)
            importlib.import_module(f"propdyn.cli.{module}").register(sub)
            return typer.main.get_group(sub).commands[name]
    raise KeyError(name)


class LazyCommands(TyperGroup):
    """The root group: placeholders until a command is resolved to be run."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        for name, module, help_text in COMMANDS:
            self.commands.setdefault(name, _NotLoaded(name, module, help_text))

    def resolve_command(self, ctx, args):
        name, command, rest = super().resolve_command(ctx, args)
        if isinstance(command, _NotLoaded):
            command = self.commands[name] = load_command(name)
            if name in COMPILING_COMMANDS:
                command = _with_compile_notice(command)
        return name, command, rest


def _with_compile_notice(command: TyperCommand) -> TyperCommand:
    invoke = command.invoke

    def invoke_with_notice(ctx):
        from propdyn.cli.warmup import CompileNotice

        with CompileNotice(listen=True, record=True):  # (a run imports numba anyway)
            return invoke(ctx)

    command.invoke = invoke_with_notice
    return command


app = typer.Typer(
    name="propdyn",
    help="Simulate spacecraft whose mass moves and leaves: tanks, thrusters, slosh.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    cls=LazyCommands,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"propdyn {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                 help="Print the version and exit."),
) -> None:
    """propdyn: variable-mass spacecraft dynamics from TOML scenarios."""


# The interpreter's shutdown, and every full garbage collection of a run, traverses everything
# a command imported (numba, llvmlite, pydantic's schema: some hundred thousand objects, 0.4 s
# of a warm `propdyn run`; issue 12, bench/bench_startup.py). Frozen objects are not traversed.
# Only when the command owns the process (the console script): an in-process caller (tests,
# a notebook) keeps its own collector untouched.
_owns_process = False


def freeze_long_lived() -> None:
    """After a command's heavy imports: they live until exit, later collections skip them."""
    if _owns_process:
        gc.freeze()


def main() -> None:
    global _owns_process
    from propdyn.run_control import exit_on_signals

    exit_on_signals()  # a signal before a command handles its own: exit 130/143, no traceback
    _owns_process = True
    try:
        app()
    finally:
        gc.freeze()  # nothing left to collect that matters: shutdown skips the whole heap
