"""One module per subcommand; each holds only click glue over the core.

The command line imports a command's module only when that command runs or its help is
shown (:class:`carlatune.commands.lazy.LazyGroup`); ``carlatune --help`` lists them from
the one-line helps here, which ``tests/test_cli_startup.py`` holds equal to the commands'
own.
"""

from __future__ import annotations

from carlatune.commands.lazy import Registry

COMMANDS: Registry = {
    "dry-run": ("carlatune.commands.tune:dry_run",
                "Tune PROFILE (a built-in name or a file) against its simulated plant, in "
                "simulated time."),
    "run": ("carlatune.commands.tune:run", "Tune PROFILE on the real machine."),
    "resume": ("carlatune.commands.tune:resume",
               "Continue an interrupted run exactly where it stopped."),
    "identify": ("carlatune.commands.identify:identify",
                 "Identify PROFILE's loop: one set-point step on the drive's own gains "
                 "(or, --bump, an output bump in manual mode), recorded; a FOPDT, SOPDT "
                 "or integrating model fitted to pv on u; the "
                 "model file, and the gains of the SIMC, lambda and AMIGO rules with their "
                 "predicted reward."),
    "export": ("carlatune.commands.export:export_command",
               "Write the tuned-gains file of a run: values with units, baseline, measured "
               "metrics of the recommended, best and baseline trials, provenance."),
    "apply": ("carlatune.commands.apply:apply_command",
              "Write a run's recommended values into the machine (every channel they "
              "write, derived values too), ramped, read back and journaled; --undo puts "
              "back what the machine held before."),
    "report": ("carlatune.commands.report:report_command",
               "Plot a run (reward, parameters and policy, densities, ESCARLA phases, "
               "signals) and write report.html with the plots embedded."),
    "profiles": ("carlatune.commands.profiles:profiles",
                 "The built-in machine profiles, and checks of your own."),
    "serve": ("carlatune.commands.serve:serve",
              "Serve a simulated MACHINE over Modbus or CAN, in wall-clock time."),
    "bench": ("carlatune.commands.bench:bench",
              "Benchmarks that print tables of measured numbers (seeds fixed)."),
}
