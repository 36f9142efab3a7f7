"""``python -m rheosim`` runs the command-line tool."""

from rheosim.cli import main

if __name__ == "__main__":
    main()
