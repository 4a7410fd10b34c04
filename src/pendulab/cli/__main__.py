"""``python -m pendulab.cli``: the command line (:func:`pendulab.cli.main`)."""

from pendulab.cli import main

if __name__ == "__main__":
    main()
