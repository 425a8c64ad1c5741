"""`slungload mavlink-key -o FILE [--force]`: a new MAVLink 2 signing key for both link ends."""

import os
import secrets
import sys

from ..links.mavlink_codec import load_signing_key

__all__ = ['register', 'write_key']

KEY_BYTES = 32


def register(sub) -> None:
    p = sub.add_parser('mavlink-key', help='write a new MAVLink 2 signing key (64 hex digits, '
                       'mode 0600)')
    p.add_argument('-o', '--output', required=True, metavar='FILE',
                   help='key file to create')
    p.add_argument('--force', action='store_true', help='overwrite an existing file')
    p.set_defaults(func=run)


def write_key(path: str, force: bool = False) -> bytes:
    """Write 32 random bytes as 64 hex digits and a newline, mode 0600.

    Raises:
        FileExistsError: If ``path`` exists and ``force`` is False.
        OSError: If the file cannot be written.
    """
    key = secrets.token_bytes(KEY_BYTES)
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if force else os.O_EXCL)
    # Created 0600 from the start, so the key is never readable by others, not even briefly.
    fd = os.open(path, flags, 0o600)
    try:
        os.fchmod(fd, 0o600)  # an existing file overwritten with --force keeps no wider mode
        os.write(fd, (key.hex() + '\n').encode('ascii'))
    finally:
        os.close(fd)
    return key


def run(args) -> int:
    path = os.path.abspath(args.output)
    try:
        key = write_key(path, args.force)
    except FileExistsError:
        print(f'slungload mavlink-key: {path} exists; not overwritten (use --force to replace '
              'it, and then install the new key on every end of the link)', file=sys.stderr)
        return 1
    except OSError as exc:
        print(f'slungload mavlink-key: cannot write {path}: {exc}', file=sys.stderr)
        return 1
    if load_signing_key(path) != key:  # the format both link ends read
        print(f'slungload mavlink-key: {path} does not read back as the key written',
              file=sys.stderr)
        return 1
    print(f'wrote a 32-byte MAVLink 2 signing key to {path} (mode 0600)')
    print(f'  drone bridge:  mavlink.signing_key_file: {path}')
    print(f'  simulator:     sim.mavlink.signing_key_file: {path}')
    print('  e.g. slungload fly --sim --set mavlink.signing_key_file=' + path
          + ' --sim-set sim.mavlink.signing_key_file=' + path)
    print('A real PX4/ArduPilot needs the same key installed (SETUP_SIGNING, e.g. from '
          'QGroundControl or MAVProxy "signing setup"); until then it rejects nothing and its '
          'unsigned replies are rejected here, so commands time out.')
    return 0
