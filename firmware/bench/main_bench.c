/*
 * main_bench.c - main of the test/benchmark image: nothing runs at reset except this idle loop;
 * the Unicorn runner calls ehss_compensate, ehss_loop_step and the float anchor directly (the
 * link keeps them with --undefined). Same objects and flags as the flash image.
 */
int main(void);

int main(void)
{
    for (;;) {
        __asm__ volatile("wfi");
    }
}
