"""Blender script: import a BVH with Blender's own importer, dump joint world positions.

Run headless::

    blender -b --factory-startup --python bvh_positions.py -- IN.bvh OUT.json MODE [MODE]

MODE ``raw`` imports with axis_forward='Y', axis_up='Z', which leaves the file's
coordinates unchanged; ``default`` uses the importer's default axes (-Z forward,
Y up), under which a Y-up file stands upright along Blender's Z. Each mode imports
the file once more. OUT.json gets ``{MODE: {"names": [...], "positions": F x J x 3,
"first_frame": 1}}``: each pose bone's head in world space, per frame (scene frame
``first_frame + k`` holds BVH frame k).
"""

import builtins
import json
import sys

import bpy
import io_anim_bvh.import_bvh as import_bvh


def _open_without_universal_newlines(file, mode="r", *args, **kwargs):
    # Debian's Blender 3.4.1 opens BVH files with mode 'rU', which Python 3.11 rejects.
    return builtins.open(file, mode.replace("U", ""), *args, **kwargs)


def import_positions(in_path, axes):
    """Import ``in_path`` with the named axes; return names, positions and first frame."""
    options = {"axis_forward": "Y", "axis_up": "Z"} if axes == "raw" else {}
    before = set(bpy.context.scene.objects)
    result = bpy.ops.import_anim.bvh(filepath=in_path, **options)
    if "FINISHED" not in result:
        raise SystemExit(f"import failed: {result}")
    obj = next(o for o in bpy.context.scene.objects
               if o.type == "ARMATURE" and o not in before)
    action = obj.animation_data.action
    first, last = (int(round(v)) for v in action.frame_range)
    names = [b.name for b in obj.pose.bones]
    frames = []
    for frame in range(first, last + 1):
        bpy.context.scene.frame_set(frame)
        frames.append([list(obj.matrix_world @ b.head) for b in obj.pose.bones])
    return {"names": names, "positions": frames, "first_frame": first}


def main(argv):
    in_path, out_path, modes = argv[0], argv[1], argv[2:] or ["raw"]
    import_bvh.open = _open_without_universal_newlines
    out = {mode: import_positions(in_path, mode) for mode in modes}
    with open(out_path, "w") as stream:
        json.dump(out, stream)


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:])
