"""Label a dataset against a template: the same as ``pgse label`` (see ``--help``).

    python scripts/label_dataset.py --template template.ply --input scans/ --output labels/ --workers 2
"""

import sys

from pgse_torch.cli import main

if __name__ == "__main__":
    sys.exit(main(["label", *sys.argv[1:]]))
