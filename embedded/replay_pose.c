/* Replays the pose trace (trace_pose.h, from embedded/pose_step.py) through the float C
 * pose step on a bare-metal Cortex-M4F (QEMU mps2-an386): embedded/replay.c with
 * REPLAY_POSE 1, so that both replay programs share one text (the output lines, the
 * calibration and the state-size line are the same, with Fe[0..5]).
 */
#define REPLAY_POSE 1
#include "replay.c"
