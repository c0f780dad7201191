"""The simulated test rigs driven from the command line: a walking run's joint replayed on the dynamometer, a fiber's tensile tests read and fitted, synthetic tensile tests."""
