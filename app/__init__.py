"""The application on top of the packages: the `stepmpc` command, sessions of the emulator and the
runtime, their summary and plots, and the benchmarks that drive more than one package."""
