"""The error botlab reports to a user as one line (the CLI prints it and exits with status 2)."""


class BotlabError(Exception):
    """Bad input: a file, message, option or value, named in the message."""
