"""Apps around the core: what-if and the planner that asks the twin, scenario generation, the papers'
reproduction, the front picker, the viewer launcher, the run helper of the command line, training data."""
