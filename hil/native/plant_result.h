/*
 * plant_result.h - the native plant's result file: why it ended, its exit status and error,
 * the counters, the real-time set-up it got, the final state and every non-empty histogram
 * bin (read by ehss.hil.native.build.result_dict).
 */
#ifndef EHSS_PLANT_RESULT_H
#define EHSS_PLANT_RESULT_H

#include "ehss_linux_rt.h"

/* Write the result file at path: 0, or -1 with one line on stderr. */
int plant_write_result(const char *path, const char *why, int status,
                       const ehss_linux_rt_t *rt);

#endif /* EHSS_PLANT_RESULT_H */
