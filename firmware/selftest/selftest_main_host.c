/* Host entry of the self-test: exit code = number of failed checks (capped). */
#include <stdio.h>

#include "selftest.h"

void selftest_print(const char *s) { fputs(s, stdout); }

int main(void) {
    int f = selftest_run();
    return f > 100 ? 100 : f;
}
