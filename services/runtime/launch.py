"""The command line of ``tdacm run <service>``: arguments, logging, settings, exit statuses.

:func:`services.runtime.service.run_service` runs a service through these; an emulator through
:func:`services.runtime.emulator.emulator_main`, which runs it standalone or as a bus service.
"""

from __future__ import annotations

import argparse
import logging
import sys
from typing import TypeVar

from services.runtime.settings import ServiceSettings, load_settings, settings_table
from tdacm.errors import ConfigError

S = TypeVar("S", bound=ServiceSettings)

EXIT_OK, EXIT_FAILURE, EXIT_CONFIG = 0, 1, 2
"""Exit statuses: a clean stop, a failure (setup, a thread, teardown), a bad configuration."""


def parse_args(service_name: str, argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog=f"tdacm run {service_name}",
                                     description=f"Run the {service_name} service.")
    parser.add_argument("--config", help="YAML settings file")
    parser.add_argument("--set", dest="overrides", action="append", default=[],
                        metavar="KEY=VALUE", help="override a setting (dotted key, YAML value)")
    parser.add_argument("--print-settings", nargs="?", const="table", default=None,
                        choices=("table", "json"), metavar="json",
                        help="print every setting with its value, default and description "
                        "and exit; 'json': the effective settings as one JSON object")
    parser.add_argument("--log-level", choices=("DEBUG", "INFO", "WARNING", "ERROR"),
                        help="the same as --set log_level=LEVEL (and it wins over it)")
    args = parser.parse_args(argv)
    if args.log_level:
        args.overrides.append(f"log_level={args.log_level}")
    return args


def configure_logging(level: str, instance: str) -> None:
    logging.basicConfig(level=getattr(logging, level),
                        format=f"%(asctime)s %(levelname)s [{instance}] %(name)s: %(message)s",
                        stream=sys.stderr, force=True)


def settings_from_cli(name: str, model: type[S], argv: list[str] | None) -> S | int:
    """``--config``/``--set``/``--print-settings`` for the program ``tdacm run <name>``: the
    settings, or the exit status to return (2 with the reason on a bad configuration, 0 after
    printing them). Services get it through :func:`run_service`; emulators call it directly."""
    args = parse_args(name, argv)
    try:
        settings = load_settings(model, args.config, args.overrides)
    except ConfigError as exc:
        print(f"tdacm run {name}: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    if args.print_settings == "json":
        print(settings.model_dump_json(indent=2))
        return EXIT_OK
    if args.print_settings:
        print(settings_table(settings))
        return EXIT_OK
    return settings
