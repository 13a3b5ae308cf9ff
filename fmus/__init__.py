"""The human-motion FMU: its C sources (``human_motion/``), the build (:mod:`fmus.build`) and, in a wheel or
after ``make setup``, the built ``build/human_motion.fmu`` (package data, found by ``twin.core.components.human.fmu_path``)."""
