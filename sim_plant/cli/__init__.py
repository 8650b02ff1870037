"""``mr-sim``: argument parsing and printing over the library; the entry point is
:func:`sim_plant.cli.main.main`."""
