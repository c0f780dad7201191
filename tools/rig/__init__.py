"""The simulated test rigs driven from the command line: a walking run's joint replayed on the dynamometer, synthetic tensile tests."""
