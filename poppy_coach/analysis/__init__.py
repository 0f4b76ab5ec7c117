"""Pure computation on skeleton data: no I/O, no robot. Everything here runs on recordings alone."""
