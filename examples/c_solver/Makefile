# The example C solver of rmpbench's C ABI: `make` builds libdual_newton.so here.
# BUILD: where the library goes; INCLUDE: the folder of rmpbench_solver.h (this checkout's
# by default; for an installed rmpbench:
#   make INCLUDE="$(python -c 'import rmpbench, os; print(os.path.dirname(rmpbench.c_abi_header()))')"
CC = gcc
CFLAGS ?= -O2 -std=c11 -Wall -Wextra -Werror -fPIC
BUILD ?= .
INCLUDE ?= ../../rmpbench/c_abi
LIB = $(BUILD)/libdual_newton.so

$(LIB): dual_newton.c $(INCLUDE)/rmpbench_solver.h
	$(CC) $(CFLAGS) -D_POSIX_C_SOURCE=199309L -I$(INCLUDE) -shared -o $@ dual_newton.c -lm

clean:
	rm -f $(LIB)

.PHONY: clean
