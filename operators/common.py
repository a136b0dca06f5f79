"""What the operators share: the active grid, the poll that needs one, error reporting."""


def active_grid(context):
    ob = context.active_object
    return ob if ob is not None and ob.type == "MESH" and ob.swell.is_grid else None


class NeedsGrid:
    """Operator mixin: greyed out, with a tooltip saying why, unless a swell grid is active."""

    @classmethod
    def poll(cls, context):
        if active_grid(context) is None:
            cls.poll_message_set("Select a swell grid first (Load Sample Swell or Import Height Fields)")
            return False
        return True


def fail(op, err, *, subject: str = "the job") -> set:
    """Report ``err`` as the operator's error and cancel (nothing was changed); an out-of-memory error is said
    as such, naming ``subject``."""
    if isinstance(err, MemoryError):
        err = f"{subject}: out of memory; use fewer frames or a smaller grid. Nothing was changed"
    op.report({"ERROR"}, str(err))
    return {"CANCELLED"}
