"""`python -m jaxzms.cli`: the `jaxzms` command."""

from jaxzms.cli import main

main()
