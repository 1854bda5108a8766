"""Smoke test of an installed workspace: rclpy and the heli_msgs Python bindings import and work."""

import sys


def main(argv=None):
    import rclpy  # noqa: F401  (the import itself is the check)
    from rclpy.serialization import deserialize_message, serialize_message

    import heli_msgs.msg

    types = sorted(
        name for name, obj in vars(heli_msgs.msg).items()
        if isinstance(obj, type) and hasattr(obj, 'get_fields_and_field_types'))
    if not types:
        print('heli install BROKEN: heli_msgs.msg holds no message types', file=sys.stderr)
        return 1
    # A CDR round trip loads the C type support of every message, not only its Python class.
    for name in types:
        cls = getattr(heli_msgs.msg, name)
        if deserialize_message(serialize_message(cls()), cls) != cls():
            print(f'heli install BROKEN: {name} does not survive a CDR round trip', file=sys.stderr)
            return 1
    print('heli install OK: ' + ', '.join(f'heli_msgs/msg/{name}' for name in types))
    return 0


if __name__ == '__main__':
    sys.exit(main())
