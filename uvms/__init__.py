"""Command-line front end of the UVMS toolchain (``uvms``)."""
