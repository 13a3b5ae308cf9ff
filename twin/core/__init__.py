"""The simulation core: the master loop over the components of one run, the Context that holds its state,
the cell, the recorder, the scenario and its configuration. It imports no app (live, review, experiment,
commands, apps).
"""
