# A single PostgreSQL for trying the cluster out: one pod, one volume, no replica, no
# backups, no failover. In production run PostgreSQL with an operator (CloudNativePG, for
# one) or a managed database, and point Secret "sgnav", key storage-url, at it (add
# ?sslmode=require when it asks for TLS). This one runs without TLS, so it must be reached
# over a network you trust.
apiVersion: v1
kind: Service
metadata:
  name: sgnav-postgres
  labels:
    app.kubernetes.io/name: sgnav
    app.kubernetes.io/component: database
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: sgnav
    app.kubernetes.io/component: database
  ports:
    - name: postgres
      port: 5432
      targetPort: postgres
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: sgnav-postgres
  labels:
    app.kubernetes.io/name: sgnav
    app.kubernetes.io/component: database
spec:
  serviceName: sgnav-postgres
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: sgnav
      app.kubernetes.io/component: database
  template:
    metadata:
      labels:
        app.kubernetes.io/name: sgnav
        app.kubernetes.io/component: database
    spec:
      automountServiceAccountToken: false
      securityContext:
        # The postgres image's own user (uid and gid 999).
        runAsNonRoot: true
        runAsUser: 999
        runAsGroup: 999
        fsGroup: 999
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: postgres
          image: postgres:15
          env:
            - name: POSTGRES_USER
              value: sgnav
            - name: POSTGRES_DB
              value: sgnav
            - name: POSTGRES_PASSWORD
              valueFrom:
                secretKeyRef:
                  name: sgnav-postgres
                  key: password
            # A directory below the mount point, which may hold lost+found.
            - name: PGDATA
              value: /var/lib/postgresql/data/pgdata
          ports:
            - name: postgres
              containerPort: 5432
          readinessProbe:
            exec:
              command: ["pg_isready", "-h", "127.0.0.1", "-U", "sgnav", "-d", "sgnav"]
            periodSeconds: 5
          livenessProbe:
            exec:
              command: ["pg_isready", "-h", "127.0.0.1", "-U", "sgnav", "-d", "sgnav"]
            initialDelaySeconds: 30
            periodSeconds: 10
          resources:
            requests:
              cpu: 500m
              memory: 512Mi
            limits:
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /var/lib/postgresql/data
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
