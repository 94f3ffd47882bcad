/* Self-test of the protocol and the control core against the shared golden vectors;
 * the same source runs on the host and on the Cortex-M4F under QEMU. */
#ifndef SELFTEST_H
#define SELFTEST_H
void selftest_print(const char *s); /* provided by the platform */
int selftest_run(void);             /* number of failed checks */
#endif
